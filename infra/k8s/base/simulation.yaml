# The simulation service: live sessions of the closed loop, streamed over WebSockets; controllers call inference.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: simulation
  labels: {app.kubernetes.io/name: simulation, app.kubernetes.io/part-of: neckhead}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: simulation}
  template:
    metadata:
      labels: {app.kubernetes.io/name: simulation, app.kubernetes.io/part-of: neckhead}
    spec:
      terminationGracePeriodSeconds: 20
      securityContext: {runAsNonRoot: true, runAsUser: 10001}
      containers:
        - name: simulation
          image: neckhead-simulation:latest
          args: ["sim", "--host", "0.0.0.0", "--port", "8100"]
          env:
            - {name: NECKHEAD_ENV, value: prod}
            - name: NECKHEAD_SIM_TOKEN
              valueFrom: {secretKeyRef: {name: neckhead-secrets, key: sim-token}}
            - {name: NECKHEAD_SIM_CONTROLLERS, value: '{"sda": "http://inference:8000/sda-fast"}'}
          ports:
            - {name: http, containerPort: 8100}
          livenessProbe:
            httpGet: {path: /v1/health/live, port: http}
            periodSeconds: 10
            failureThreshold: 3
          readinessProbe:
            httpGet: {path: /v1/health/ready, port: http}
            periodSeconds: 5
            failureThreshold: 2
          resources:
            requests: {cpu: "2", memory: 1Gi}
            limits: {cpu: "4", memory: 2Gi}
---
apiVersion: v1
kind: Service
metadata:
  name: simulation
  labels: {app.kubernetes.io/name: simulation, app.kubernetes.io/part-of: neckhead}
spec:
  selector: {app.kubernetes.io/name: simulation}
  ports:
    - {name: http, port: 8100, targetPort: http}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: simulation
  labels: {app.kubernetes.io/name: simulation, app.kubernetes.io/part-of: neckhead}
spec:
  maxUnavailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: simulation}
