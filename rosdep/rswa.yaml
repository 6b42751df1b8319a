# rosdep keys for rswa's pip dependencies that rosdistro's rosdep files (base.yaml, python.yaml)
# do not define. Add this file to rosdep's sources, then install the workspace's dependencies:
#   echo "yaml file://$PWD/rosdep/rswa.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-rswa.list
#   rosdep update && rosdep install --from-paths src --ignore-src -y
# numpy, PyYAML, matplotlib, pandas, rich, gymnasium, mujoco and tensorboard come through rosdistro's
# own keys (python3-numpy, python3-yaml, python3-matplotlib, python3-pandas, python3-rich,
# python3-gymnasium-pip, python3-mujoco-pip, python3-tensorboard-pip). The versions tested are in
# constraints.txt; each package's setup.py pins them. tests/test_packages.py holds this file to
# rosdistro's key list (tests/fixtures/rosdistro-keys.txt): no key here is one of rosdistro's.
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
# torch: rosdistro's python3-pytorch-pip installs torchvision too, from pip's default index, which
# serves the CUDA build; rswa pins torch alone, the CPU build (install it first: README).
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
