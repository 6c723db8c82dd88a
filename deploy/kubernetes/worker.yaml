# Ingest workers: `heatseek worker` takes tasks from the shared queue in
# PostgreSQL and serves no HTTP (so no probes). On SIGTERM it finishes its
# current task first: the grace period is long. No `replicas`: the KEDA
# ScaledObject (worker-scaling.yaml) owns it; without KEDA, add one.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: heatseek-worker
  labels:
    app.kubernetes.io/name: heatseek
    app.kubernetes.io/component: worker
spec:
  selector:
    matchLabels:
      app.kubernetes.io/name: heatseek
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: heatseek
        app.kubernetes.io/component: worker
    spec:
      terminationGracePeriodSeconds: 120
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: heatseek
          image: registry.example.com/heatseek:latest # built from docker/Dockerfile
          args: ["worker"] # after the image's ENTRYPOINT `heatseek`
          env:
            - name: HEATSEEK_STORE__URL
              valueFrom:
                secretKeyRef: { name: heatseek, key: store-url }
            - name: HEATSEEK_SERVER__MEMORY_BUDGET # see query.yaml
              value: "2147483648"
            - name: HEATSEEK_LOG
              value: info
          resources:
            requests: { cpu: "1", memory: 2Gi }
            limits: { memory: 4Gi }
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          emptyDir: {}
