# rosdep keys for rswa's pip dependencies that rosdistro's rosdep/python.yaml does not define.
# Add this file to rosdep's sources, then install the workspace's dependencies:
#   echo "yaml file://$PWD/rosdep/rswa.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-rswa.list
#   rosdep update && rosdep install --from-paths src --ignore-src -y
# numpy, PyYAML and matplotlib come through rosdistro's own keys (python3-numpy, python3-yaml,
# python3-matplotlib). Install torch's CPU build first (README), or pip picks its CUDA build.
# The versions tested are in constraints.txt; each package's setup.py pins them.
python3-dm-control-pip:
  debian:
    pip:
      packages: [dm-control]
  fedora:
    pip:
      packages: [dm-control]
  ubuntu:
    pip:
      packages: [dm-control]
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  fedora:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
python3-gymnasium-pip:
  debian:
    pip:
      packages: [gymnasium]
  fedora:
    pip:
      packages: [gymnasium]
  ubuntu:
    pip:
      packages: [gymnasium]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  fedora:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-mujoco-pip:
  debian:
    pip:
      packages: [mujoco]
  fedora:
    pip:
      packages: [mujoco]
  ubuntu:
    pip:
      packages: [mujoco]
python3-ray-pip:
  debian:
    pip:
      packages: [ray]
  fedora:
    pip:
      packages: [ray]
  ubuntu:
    pip:
      packages: [ray]
python3-rich-pip:
  debian:
    pip:
      packages: [rich]
  fedora:
    pip:
      packages: [rich]
  ubuntu:
    pip:
      packages: [rich]
python3-rliable-pip:
  debian:
    pip:
      packages: [rliable]
  fedora:
    pip:
      packages: [rliable]
  ubuntu:
    pip:
      packages: [rliable]
python3-safetensors-pip:
  debian:
    pip:
      packages: [safetensors]
  fedora:
    pip:
      packages: [safetensors]
  ubuntu:
    pip:
      packages: [safetensors]
python3-tensorboard-pip:
  debian:
    pip:
      packages: [tensorboard]
  fedora:
    pip:
      packages: [tensorboard]
  ubuntu:
    pip:
      packages: [tensorboard]
python3-torch-pip:
  debian:
    pip:
      packages: [torch]
  fedora:
    pip:
      packages: [torch]
  ubuntu:
    pip:
      packages: [torch]
