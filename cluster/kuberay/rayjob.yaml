# KubeRay RayJob: create a cluster, run one mabgrasp plan on it, tear it down.
# (ray.io/v1; KubeRay >= 1.5.1 for authOptions.)
#
#   kubectl apply -f cluster/kuberay/rayjob.yaml
#   kubectl get rayjob mabgrasp-plan-ellipse            # JOB STATUS / DEPLOYMENT STATUS
#   kubectl logs -f job/mabgrasp-plan-ellipse           # the submitter's log = job output (JSON)
#   kubectl delete -f cluster/kuberay/rayjob.yaml
#
# The rayClusterSpec mirrors raycluster.yaml, smaller and without autoscaling.
# Validate offline with `python -m pytest tests/cluster -q` (see cluster/README.md).
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: mabgrasp-plan-ellipse
  labels:
    app.kubernetes.io/name: mabgrasp
    app.kubernetes.io/component: ray-job
spec:
  entrypoint: mabgrasp plan ellipse --policy thompson --max-pulls 10000 --json
  # A Kubernetes Job (the "submitter") runs `ray job submit` against the head
  # and follows the job's logs.
  submissionMode: K8sJobMode
  # Delete the RayCluster once the job finished, after a grace period for logs.
  shutdownAfterJobFinishes: true
  ttlSecondsAfterFinished: 600
  # Give up (and fail the RayJob) after an hour; do not retry a failed plan.
  activeDeadlineSeconds: 3600
  backoffLimit: 0
  submitterConfig:
    backoffLimit: 2
  rayClusterSpec:
    rayVersion: "2.61.0"
    authOptions:
      mode: token
    headGroupSpec:
      rayStartParams:
        num-cpus: "0"
        dashboard-host: "0.0.0.0"
      template:
        metadata:
          labels:
            app.kubernetes.io/name: mabgrasp
            app.kubernetes.io/component: ray-head
        spec:
          containers:
            - name: ray-head
              image: ghcr.io/mabgrasp/mabgrasp:0.1.0
              imagePullPolicy: IfNotPresent
              ports:
                - containerPort: 6379
                  name: gcs-server
                - containerPort: 8265
                  name: dashboard
                - containerPort: 10001
                  name: client
              resources:
                requests:
                  cpu: "2"
                  memory: 4Gi
                limits:
                  cpu: "2"
                  memory: 4Gi
    workerGroupSpecs:
      - groupName: cpu
        replicas: 2
        minReplicas: 2
        maxReplicas: 2
        rayStartParams: {}
        template:
          metadata:
            labels:
              app.kubernetes.io/name: mabgrasp
              app.kubernetes.io/component: ray-worker
          spec:
            containers:
              - name: ray-worker
                image: ghcr.io/mabgrasp/mabgrasp:0.1.0
                imagePullPolicy: IfNotPresent
                resources:
                  requests:
                    cpu: "4"
                    memory: 8Gi
                  limits:
                    cpu: "4"
                    memory: 8Gi
