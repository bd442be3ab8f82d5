"""rosbag2 bags of a robot's topics: reading and writing, recording and replaying, and bags to datasets."""
