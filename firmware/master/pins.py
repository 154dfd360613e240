# The master's pin map and board capabilities, as data (docs/pins.md, "Master"): read by the board module and the
# simulator. UART0 keeps its own pins, TX 1 / RX 3, for the slave link (no constant: UART(0) uses them unswapped).
OLED_SDA = 4  # I2C to the SSD1306 (D2): no boot-strap role, silent at boot
OLED_SCL = 5  # (D1)
MAINTENANCE = 16  # pulled up externally (10 k); a jumper to GND at power-up leaves the REPL on UART0 (docs/pins.md)
