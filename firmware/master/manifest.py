# What ships to the master board: (source under firmware/, destination on the board). Deploy and freezing read this.
FILES = (
    ("common/__init__.py", "common/__init__.py"),
    ("common/frame.py", "common/frame.py"),
    ("common/messages.py", "common/messages.py"),
    ("master/__init__.py", "master/__init__.py"),
    ("master/config.py", "master/config.py"),
    ("master/kinematics.py", "master/kinematics.py"),
    ("master/odometry.py", "master/odometry.py"),
    ("master/paths.py", "master/paths.py"),
    ("master/follow.py", "master/follow.py"),
    ("master/goal.py", "master/goal.py"),
    ("master/slave_link.py", "master/slave_link.py"),
    ("master/node.py", "master/node.py"),
    ("master/pins.py", "master/pins.py"),
    ("master/store.py", "master/store.py"),
    ("master/board.py", "master/board.py"),
    ("master/main.py", "main.py"),
)
