"""Typed errors of the segmenter: bad input arrays, bad saved state."""


class SegmenterInputError(ValueError):
    """An input array or sequence has the wrong shape, dtype, range or contains non-finite values.

    The message names the argument (and episode / row where known), what was expected and what was given.
    """


class SegmenterStateError(ValueError):
    """A saved segmenter state (tensors or JSON config) is missing entries or is inconsistent."""
