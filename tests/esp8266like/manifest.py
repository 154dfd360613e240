# esp8266 freezes asyncio too (boards/ESP8266_GENERIC/manifest_2MiB.py); frozen code and its qstrs live in ROM
include("$(MPY_DIR)/extmod/asyncio")
