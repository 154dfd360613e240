# What ships to the slave board: (source under firmware/, destination on the board). Deploy and freezing read this.
FILES = (
    ("common/__init__.py", "common/__init__.py"),
    ("common/frame.py", "common/frame.py"),
    ("common/messages.py", "common/messages.py"),
    ("slave/__init__.py", "slave/__init__.py"),
    ("slave/quadrature.py", "slave/quadrature.py"),
    ("slave/speed.py", "slave/speed.py"),
    ("slave/pi.py", "slave/pi.py"),
    ("slave/motor.py", "slave/motor.py"),
    ("slave/control.py", "slave/control.py"),
    ("slave/config.py", "slave/config.py"),
    ("slave/app.py", "slave/app.py"),
    ("slave/pins.py", "slave/pins.py"),
    ("slave/store.py", "slave/store.py"),
    ("slave/node.py", "slave/node.py"),
    ("slave/board.py", "slave/board.py"),
    ("slave/main.py", "main.py"),
)
