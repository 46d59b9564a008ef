# Ray cluster-launcher config for an on-premise cluster of existing machines.
#
#   ray up cluster/onprem.yaml        # start (or update) the cluster
#   ray attach cluster/onprem.yaml    # shell on the head node
#   ray down cluster/onprem.yaml      # stop Ray on all nodes
#
# Every machine needs an SSH login for `auth.ssh_user` with the key below, and
# Docker installed and usable by that user: Ray runs inside the mabgrasp image.
# The addresses are documentation placeholders (RFC 5737, 192.0.2.0/24):
# replace them with your machines before running `ray up`.
# Validate offline with `python -m pytest tests/cluster -q` (see cluster/README.md).

cluster_name: mabgrasp-onprem

provider:
  type: local
  head_ip: 192.0.2.10
  worker_ips:
    - 192.0.2.11
    - 192.0.2.12
    - 192.0.2.13

auth:
  ssh_user: ubuntu
  ssh_private_key: ~/.ssh/id_ed25519

# Every node runs this image; it is built by docker/Dockerfile. Push it to a
# registry every node can pull from (or `docker load` it on each machine and set
# pull_before_run to false).
docker:
  image: ghcr.io/mabgrasp/mabgrasp:0.1.0
  container_name: mabgrasp_ray
  pull_before_run: true
  run_options:
    - --ulimit nofile=65536:65536

# Ray token authentication: `ray up` ships this machine's token (creating
# ~/.ray/auth_token if needed) and starts every node with RAY_AUTH_MODE=token.
auth_mode: token

# On-prem clusters keep all listed workers; the launcher caps max_workers at the
# number of worker_ips.
max_workers: 3
idle_timeout_minutes: 5

# The image already holds mabgrasp and its dependencies: nothing to install.
initialization_commands: []
setup_commands: []
head_setup_commands: []
worker_setup_commands: []

head_start_ray_commands:
  - ray stop
  - ulimit -n 65536; ray start --head --port=6379 --autoscaling-config=~/ray_bootstrap_config.yaml
worker_start_ray_commands:
  - ray stop
  - ulimit -n 65536; ray start --address=$RAY_HEAD_IP:6379

file_mounts: {}
cluster_synced_files: []
file_mounts_sync_continuously: false
rsync_exclude: []
rsync_filter: []
