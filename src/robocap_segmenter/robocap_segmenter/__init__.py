"""robocap_segmenter."""
