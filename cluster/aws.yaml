# Ray cluster-launcher config for AWS EC2.
#
#   ray up cluster/aws.yaml           # launch (or update) the cluster
#   ray dashboard cluster/aws.yaml    # forward the dashboard/job API to localhost:8265
#   ray down cluster/aws.yaml         # terminate every node
#
# `ray up` needs AWS credentials (boto3's usual sources). On first use it creates
# an IAM instance profile, a security group and an SSH key pair, and picks Ray's
# default AMI for the region (it has Docker), since node_config sets no ImageId.
# Validate offline with `python -m pytest tests/cluster -q` (see cluster/README.md).

cluster_name: mabgrasp

# Global cap on worker nodes in addition to the head.
max_workers: 8
upscaling_speed: 1.0
idle_timeout_minutes: 5

provider:
  type: aws
  region: us-west-2
  availability_zone: us-west-2a,us-west-2b
  # Terminate idle nodes instead of stopping them (no stopped-instance storage bill).
  cache_stopped_nodes: false

auth:
  ssh_user: ubuntu

# Every node runs this image; it is built by docker/Dockerfile and must be pushed
# to a registry the instances can pull from.
docker:
  image: ghcr.io/mabgrasp/mabgrasp:0.1.0
  container_name: mabgrasp_ray
  pull_before_run: true
  run_options:
    - --ulimit nofile=65536:65536

# Ray token authentication: `ray up` ships this machine's token (creating
# ~/.ray/auth_token if needed) and starts every node with RAY_AUTH_MODE=token.
auth_mode: token

head_node_type: ray.head.default

available_node_types:
  ray.head.default:
    # CPU/memory are detected from the instance type at `ray up`. The head runs
    # the driver and the GCS; keep it free of bandit work on large clusters by
    # setting resources: {"CPU": 0}.
    resources: {}
    node_config:
      InstanceType: m5.xlarge
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs:
            VolumeSize: 100
            VolumeType: gp3
  ray.worker.cpu:
    # Reward evaluation is CPU-bound (numba): compute-optimised spot instances.
    min_workers: 1
    max_workers: 8
    resources: {}
    node_config:
      InstanceType: c6i.2xlarge
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs:
            VolumeSize: 100
            VolumeType: gp3
      InstanceMarketOptions:
        MarketType: spot

file_mounts: {}
cluster_synced_files: []
file_mounts_sync_continuously: false
rsync_exclude: []
rsync_filter: []

# These run on the host before Docker is set up.
initialization_commands: []
# The image already holds mabgrasp and its dependencies: nothing to install.
setup_commands: []
# The head's autoscaler talks to EC2 through boto3. The Ray image ships it; this
# is a no-op then and only a safety net.
head_setup_commands:
  - pip install 'boto3>=1.4.8'
worker_setup_commands: []

head_start_ray_commands:
  - ray stop
  - ulimit -n 65536; ray start --head --port=6379 --object-manager-port=8076 --autoscaling-config=~/ray_bootstrap_config.yaml
worker_start_ray_commands:
  - ray stop
  - ulimit -n 65536; ray start --address=$RAY_HEAD_IP:6379 --object-manager-port=8076
