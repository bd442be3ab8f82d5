"""The observation stream as the segmenter sees it: frames assembled from messages, actions closed."""
