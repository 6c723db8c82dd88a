# Scales heatseek-worker on the shared queue's depth. Needs KEDA
# (https://keda.sh) installed in the cluster, and a Prometheus that scrapes
# GET /metrics of the query nodes (query.yaml's pod annotations; if
# server.read_key is set, /metrics needs it as a bearer token).
#
# Every query node reports the same depth (the queue is in PostgreSQL), so
# the query takes max(), not sum(). KEDA aims at `threshold` waiting tasks
# per worker: ceil(depth / 20) workers, between min and max.
apiVersion: keda.sh/v1alpha1
kind: ScaledObject
metadata:
  name: heatseek-worker
spec:
  scaleTargetRef:
    name: heatseek-worker
  minReplicaCount: 1
  maxReplicaCount: 8
  pollingInterval: 30
  advanced:
    horizontalPodAutoscalerConfig:
      behavior:
        scaleDown:
          stabilizationWindowSeconds: 300
  triggers:
    - type: prometheus
      metadata:
        serverAddress: http://prometheus-server.monitoring.svc.cluster.local # your Prometheus
        # Add a label selector (namespace, job) if other heatseek
        # deployments are scraped by the same Prometheus.
        query: max(heatseek_queue_depth)
        threshold: "20"
