"""robocap_captioner."""
