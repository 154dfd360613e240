# The simulator: fakes of the ESP8266 hardware the firmware is handed, and the physics behind them.
