"""Processor-in-the-loop: the real ATmega328P firmware ELF in simavr, in lockstep with Python.

- :mod:`.build` compiles the C harness (``harness.c``) against libsimavr, cached by content.
- :mod:`.board` drives it: :class:`PilBoard` (UART0, GPIO, PCA9685 on I2C, PWM registers).
- :mod:`.measure` turns the cycle-stamped history into latencies.
- :mod:`.host` (:class:`PilHost`) speaks protocol frames over the board's UART in lockstep.
- :mod:`.pca9685` rebuilds the Motor Shield's drive command from the I2C register writes.
"""

from .board import (
                    F_CPU_HZ,
                    FunctionCall,
                    History,
                    I2cEvent,
                    I2cWrite,
                    LostByte,
                    PilBoard,
                    PilError,
                    PinEvent,
                    PwmEvent,
                    RunResult,
                    UartByte,
                    uno_pin,
)
from .build import build_harness, default_build_dir
from .host import PilHost
from .measure import (CallStats, FrameLatency, StackUse, call_stats, frame_end_to_pin_latency,
                      stack_use)
from .pca9685 import Pca9685Mirror, channel_duty, motor_command

__all__ = [
                    "F_CPU_HZ",
                    "CallStats",
                    "FrameLatency",
                    "FunctionCall",
                    "History",
                    "I2cEvent",
                    "I2cWrite",
                    "LostByte",
                    "Pca9685Mirror",
                    "PilBoard",
                    "PilError",
                    "PilHost",
                    "PinEvent",
                    "PwmEvent",
                    "RunResult",
                    "StackUse",
                    "UartByte",
                    "build_harness",
                    "call_stats",
                    "channel_duty",
                    "default_build_dir",
                    "frame_end_to_pin_latency",
                    "motor_command",
                    "stack_use",
                    "uno_pin",
]
