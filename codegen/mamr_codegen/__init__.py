"""mamr code generator: fuzzy spec -> float reference -> certified fixed-point LUT -> C header."""

__version__ = "0.1.0"
