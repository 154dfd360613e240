# Slave board entry point: slave/board.py owns the hardware and the boot order (docs/pins.md, "Boot and the REPL
# escape"). Ctrl-C goes off first: until board.run() takes UART0 from the REPL, a 0x03 byte in the master's traffic
# would raise KeyboardInterrupt and leave the board at the prompt. Only the GPIO16 jumper leads there.
import micropython

micropython.kbd_intr(-1)
from slave import board  # noqa: E402  (after Ctrl-C is off)

board.run()
