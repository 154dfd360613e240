# The slave's pin map and board capabilities, as data (docs/pins.md): read by the board module and the simulator.
# (What only the board module reads, the GPIO_IN address, clock, UART and PWM settings, are const()s there: they
# cost the board's RAM nothing.)
PWM_L = 13  # L298N ENA
PWM_R = 15  # L298N ENB; the board's pull-down keeps it off through reset
DIR_L = 0  # L298N IN1 left (IN2 = NOT IN1 by an inverter)
DIR_R = 2  # L298N IN1 right
ENC_L_A = 4
ENC_L_B = 5
ENC_R_A = 12
ENC_R_B = 14
MAINTENANCE = 16  # pulled up externally (10 k); a jumper to GND at power-up leaves the REPL on UART0 (docs/pins.md)
HARD_IRQ = False  # the ESP8266 port has no hard pin IRQs: every handler is scheduled
