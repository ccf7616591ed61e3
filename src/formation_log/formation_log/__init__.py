"""Rosbag2-layout MCAP logs of formation runs, written and read without rosbag2."""
