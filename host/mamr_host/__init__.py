"""mamr host tooling: protocol mirror, serial link, mocap sources, dynamics model, SIL/PIL, CLI."""

__version__ = "0.1.0"
