# colcon reads this in ros2_ws/: the packages live in ../src.
build:
  base-paths: ["../src"]
  symlink-install: true
test:
  base-paths: ["../src"]
