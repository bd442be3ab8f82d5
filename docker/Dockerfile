# robocap on a stock ROS 2 Jazzy image. This machine has no Docker engine, so this file is not built in CI;
# it only uses the ROS apt packages and pip for what Jazzy does not ship (torch CPU, pybullet, sacrebleu, ...).
FROM ros:jazzy-ros-base

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-opencv python3-sklearn python3-tqdm python3-yaml python3-matplotlib \
        ros-jazzy-diagnostic-msgs \
    && rm -rf /var/lib/apt/lists/*
RUN pip3 install --break-system-packages --no-cache-dir \
        --index-url https://download.pytorch.org/whl/cpu torch==2.13.0 \
    && pip3 install --break-system-packages --no-cache-dir \
        pybullet==3.2.7 safetensors==0.8.0 sacrebleu==2.6.0 nltk==3.10.4 rosbags==0.11.9

WORKDIR /ws
COPY colcon.meta /ws/
COPY src /ws/src
RUN . /opt/ros/jazzy/setup.sh && colcon build

# `docker run --rm -it IMAGE` starts the simulator; override the command for other nodes.
CMD ["bash", "-c", ". /opt/ros/jazzy/setup.sh && . /ws/install/setup.sh && ros2 run robocap_sim node"]
