"""The one exception type of the jam_model library."""


class ModelError(ValueError):
    """A request the model cannot answer: bad input or no physical solution.

    The message names the parameter, the value given and the valid range, and, for
    requests past a physical limit (vacuum at the silicone's modulus, pressure at the
    actuator's limit point), how far the request is from that limit.
    """
