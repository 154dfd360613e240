# ddr: host tools for the two-ESP8266 differential-drive robot (one CLI, `ddr`).
