# Slave board entry point: runs the velocity loop (slave/board.py owns the hardware).
from slave import board

board.run()
