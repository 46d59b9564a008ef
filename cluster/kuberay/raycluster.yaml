# KubeRay RayCluster for mabgrasp (ray.io/v1; KubeRay >= 1.5.1 for authOptions).
#
#   kubectl apply -f cluster/kuberay/raycluster.yaml
#   kubectl get raycluster mabgrasp
#   kubectl port-forward svc/mabgrasp-head-svc 8265:8265   # dashboard + job API
#   kubectl delete -f cluster/kuberay/raycluster.yaml
#
# Head and workers run the image built by docker/Dockerfile. Quantities are
# strings and every rayStartParams value must be a string (the CRD says so).
# Validate offline with `python -m pytest tests/cluster -q` (see cluster/README.md).
apiVersion: ray.io/v1
kind: RayCluster
metadata:
  name: mabgrasp
  labels:
    app.kubernetes.io/name: mabgrasp
    app.kubernetes.io/component: ray-cluster
spec:
  rayVersion: "2.61.0"
  # KubeRay creates a Secret with a random token and sets RAY_AUTH_MODE=token and
  # RAY_AUTH_TOKEN in every Ray container.
  authOptions:
    mode: token
  enableInTreeAutoscaling: true
  autoscalerOptions:
    upscalingMode: Default
    idleTimeoutSeconds: 300
  headGroupSpec:
    rayStartParams:
      # The head runs drivers and the GCS only; bandit tasks go to workers.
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
                memory: 8Gi
              limits:
                cpu: "2"
                memory: 8Gi
  workerGroupSpecs:
    - groupName: cpu
      replicas: 2
      minReplicas: 1
      maxReplicas: 8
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
