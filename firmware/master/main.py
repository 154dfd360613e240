# Master board entry point: master/board.py owns the hardware and the boot order (docs/pins.md, "Master"). Ctrl-C
# goes off first: until board.run() takes UART0 from the REPL, a 0x03 byte in the slave's telemetry would raise
# KeyboardInterrupt and leave the board at the prompt. Only the GPIO16 jumper leads there.
import micropython

micropython.kbd_intr(-1)
from master import board  # noqa: E402  (after Ctrl-C is off)

board.run()
