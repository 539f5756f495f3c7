# The inference API (no torch, no MuJoCo): live at once, ready once its models are loaded and warmed up.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: inference
  labels: {app.kubernetes.io/name: inference, app.kubernetes.io/part-of: neckhead}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: inference}
  template:
    metadata:
      labels: {app.kubernetes.io/name: inference, app.kubernetes.io/part-of: neckhead}
    spec:
      # In-flight requests get NECKHEAD_DRAIN_TIMEOUT_S (30 s) after SIGTERM: the grace period exceeds it.
      terminationGracePeriodSeconds: 40
      securityContext: {runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001}
      containers:
        - name: inference
          image: neckhead-inference:latest
          args: ["serve", "--host", "0.0.0.0", "--port", "8000"]
          env:
            - {name: NECKHEAD_ENV, value: prod}
            - name: NECKHEAD_API_KEY
              valueFrom: {secretKeyRef: {name: neckhead-secrets, key: api-key}}
            - {name: NECKHEAD_MODELS, value: sda-fast}
            - {name: NECKHEAD_REGISTRY_DIR, value: /models}
            - {name: NECKHEAD_DRAIN_TIMEOUT_S, value: "30"}
            # Behind the web front: the rate limit keys on the forwarded client address.
            - {name: NECKHEAD_PROXY_HEADERS, value: "true"}
            - {name: NECKHEAD_FORWARDED_ALLOW_IPS, value: "*"}
          ports:
            - {name: http, containerPort: 8000}
          livenessProbe:
            httpGet: {path: /v2/health/live, port: http}
            periodSeconds: 10
            failureThreshold: 3
          readinessProbe:
            httpGet: {path: /v2/health/ready, port: http}
            periodSeconds: 5
            failureThreshold: 2
          startupProbe:
            httpGet: {path: /v2/health/live, port: http}
            periodSeconds: 2
            failureThreshold: 30
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {cpu: "2", memory: 1Gi}
          volumeMounts:
            - {name: models, mountPath: /models, readOnly: true}
      volumes:
        - name: models
          persistentVolumeClaim: {claimName: models}
---
# The one name the simulation service, the console and the web front call (http://inference:8000): kube-proxy
# balances its connections over the ready pods only. A pod leaves the endpoints when its container exits (at once)
# or its readiness probe fails (2 x 5 s for a hung one; 503 while a restarted pod loads its models), so a dead
# replica gets no new connection; what it had in flight fails once (the Service does not retry), and the simulation's
# controller falls back to reflex for that tick. tests/integration/infra/test_inference_failover.py holds the shape.
apiVersion: v1
kind: Service
metadata:
  name: inference
  labels: {app.kubernetes.io/name: inference, app.kubernetes.io/part-of: neckhead}
spec:
  selector: {app.kubernetes.io/name: inference}
  ports:
    - {name: http, port: 8000, targetPort: http}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: inference
  labels: {app.kubernetes.io/name: inference, app.kubernetes.io/part-of: neckhead}
spec:
  minAvailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: inference}
