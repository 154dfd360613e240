# The slave's pin map and board capabilities, as data (docs/pins.md): read by the board module and the simulator.
PWM_L = 13  # L298N ENA
PWM_R = 15  # L298N ENB; the board's pull-down keeps it off through reset
DIR_L = 0  # L298N IN1 left (IN2 = NOT IN1 by an inverter)
DIR_R = 2  # L298N IN1 right
ENC_L_A = 4
ENC_L_B = 5
ENC_R_A = 12
ENC_R_B = 14
MAINTENANCE = 16  # pulled up externally (10 k); a jumper to GND at power-up leaves the REPL on UART0 (docs/pins.md)
# GPIO_IN: bits 0..15 the level of every pad (outputs and PWM too: mask what you read), 16..18 the boot straps. One
# read gives both channels of both encoders. The address is a long int on the board; the values read are small.
GPIO_IN = 0x60000318
HARD_IRQ = False  # the ESP8266 port has no hard pin IRQs: every handler is scheduled
PWM_FREQ = 1000  # Hz at power-up (then the `pwm_freq` setting); one frequency for every channel, 1 kHz at most
UART_BAUD = 115200
UART_RXBUF = 256  # bytes of UART0 ring buffer: 22 ms of the line (the port's default of 16 holds 1.3 ms)
CPU_HZ = 160000000  # the port runs at 80 MHz until told (80 or 160 only)
