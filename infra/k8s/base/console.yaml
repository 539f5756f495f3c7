# The console: REST + SSE over both queues, the datasets, the runs and the registry. Its one health route
# (/v1/health) serves both probes until it has /v1/health/live and /v1/health/ready like the other services.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: console
  labels: {app.kubernetes.io/name: console, app.kubernetes.io/part-of: neckhead}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: console}
  template:
    metadata:
      labels: {app.kubernetes.io/name: console, app.kubernetes.io/part-of: neckhead, neckhead.io/redis-client: "true"}
    spec:
      terminationGracePeriodSeconds: 20
      securityContext: {runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001}
      containers:
        - name: console
          image: neckhead-console:latest
          args: ["console"]
          env:
            - {name: NECKHEAD_ENV, value: prod}
            - name: NECKHEAD_API_KEY
              valueFrom: {secretKeyRef: {name: neckhead-secrets, key: api-key}}
            - name: NECKHEAD_REDIS_PASSWORD
              valueFrom: {secretKeyRef: {name: neckhead-secrets, key: redis-password}}
            - {name: NECKHEAD_BROKER_URL, value: "redis://neckhead:$(NECKHEAD_REDIS_PASSWORD)@redis:6379/0"}
            - {name: NECKHEAD_HOST, value: 0.0.0.0}
            - {name: NECKHEAD_CONSOLE_PORT, value: "8090"}
            - {name: NECKHEAD_DATA_ROOT, value: /data}
            - {name: NECKHEAD_RUNS_ROOT, value: /runs}
            - {name: NECKHEAD_REGISTRY_DIR, value: /models}
            - {name: NECKHEAD_INFERENCE_URL, value: "http://inference:8000"}
          ports:
            - {name: http, containerPort: 8090}
          livenessProbe:
            httpGet: {path: /v1/health, port: http}
            periodSeconds: 10
            failureThreshold: 3
          readinessProbe:
            httpGet: {path: /v1/health, port: http}
            periodSeconds: 5
            failureThreshold: 2
          resources:
            requests: {cpu: 250m, memory: 256Mi}
            limits: {cpu: "1", memory: 512Mi}
          volumeMounts:
            - {name: datasets, mountPath: /data}
            - {name: runs, mountPath: /runs}
            - {name: models, mountPath: /models}
      volumes:
        - name: datasets
          persistentVolumeClaim: {claimName: datasets}
        - name: runs
          persistentVolumeClaim: {claimName: runs}
        - name: models
          persistentVolumeClaim: {claimName: models}
---
apiVersion: v1
kind: Service
metadata:
  name: console
  labels: {app.kubernetes.io/name: console, app.kubernetes.io/part-of: neckhead}
spec:
  selector: {app.kubernetes.io/name: console}
  ports:
    - {name: http, port: 8090, targetPort: http}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: console
  labels: {app.kubernetes.io/name: console, app.kubernetes.io/part-of: neckhead}
spec:
  maxUnavailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: console}
