# Query nodes: `heatseek serve` with no ingest worker of its own
# (worker.threads = 0); the library and the task queue are in PostgreSQL.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: heatseek-query
  labels:
    app.kubernetes.io/name: heatseek
    app.kubernetes.io/component: query
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: heatseek
      app.kubernetes.io/component: query
  template:
    metadata:
      labels:
        app.kubernetes.io/name: heatseek
        app.kubernetes.io/component: query
      annotations:
        # For a Prometheus that discovers pods by these annotations; the
        # worker autoscaler reads heatseek_queue_depth from it.
        prometheus.io/scrape: "true"
        prometheus.io/port: "7878"
        prometheus.io/path: /metrics
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001 # the image's `heatseek` user (USER is a name, not a uid)
      containers:
        - name: heatseek
          image: registry.example.com/heatseek:latest # built from docker/Dockerfile
          # The image's ENTRYPOINT is `heatseek`: give the subcommand as args
          # (a `command:` here would replace the entrypoint).
          args: ["serve"]
          ports:
            - name: http
              containerPort: 7878
          env:
            - name: HEATSEEK_WORKER__THREADS
              value: "0"
            - name: HEATSEEK_STORE__URL
              valueFrom:
                secretKeyRef: { name: heatseek, key: store-url }
            - name: HEATSEEK_SERVER__ADMIN_KEY
              valueFrom:
                secretKeyRef: { name: heatseek, key: admin-key }
            - name: HEATSEEK_SERVER__BIND
              value: "0.0.0.0:7878"
            # The default budget is a quarter of the node's MemTotal, not of
            # this container's limit: set it below the limit (2 GiB).
            - name: HEATSEEK_SERVER__MEMORY_BUDGET
              value: "2147483648"
            - name: HEATSEEK_LOG
              value: info
          startupProbe: # room for loading the indexes at start
            httpGet: { path: /health, port: http }
            periodSeconds: 5
            failureThreshold: 60
          readinessProbe: # 503 while starting (radii) or degraded
            httpGet: { path: /ready, port: http }
            periodSeconds: 10
            timeoutSeconds: 3
          livenessProbe:
            httpGet: { path: /health, port: http }
            periodSeconds: 20
            timeoutSeconds: 3
            failureThreshold: 3
          resources:
            requests: { cpu: "1", memory: 2Gi }
            limits: { memory: 4Gi }
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          emptyDir: {}
---
apiVersion: v1
kind: Service
metadata:
  name: heatseek
  labels:
    app.kubernetes.io/name: heatseek
    app.kubernetes.io/component: query
spec:
  selector:
    app.kubernetes.io/name: heatseek
    app.kubernetes.io/component: query
  ports:
    - name: http
      port: 80
      targetPort: http
