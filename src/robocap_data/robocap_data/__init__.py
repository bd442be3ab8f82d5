"""robocap's data, without the simulator: what a robot did, captions, datasets, bags, streams, model bundles."""
