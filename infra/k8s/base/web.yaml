# The web front: the built app and the reverse proxy of every service under one origin (infra/web). nginx resolves
# the upstreams at request time with the pod's resolver, which does not apply search domains: hence the FQDNs.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: web
  labels: {app.kubernetes.io/name: web, app.kubernetes.io/part-of: neckhead}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: web}
  template:
    metadata:
      labels: {app.kubernetes.io/name: web, app.kubernetes.io/part-of: neckhead}
    spec:
      terminationGracePeriodSeconds: 15
      securityContext: {runAsNonRoot: true, runAsUser: 101}
      containers:
        - name: web
          image: neckhead-web:latest
          env:
            - {name: NECKHEAD_SIM_UPSTREAM, value: simulation.neckhead.svc.cluster.local:8100}
            - {name: NECKHEAD_CONSOLE_UPSTREAM, value: console.neckhead.svc.cluster.local:8090}
            - {name: NECKHEAD_INFERENCE_UPSTREAM, value: inference.neckhead.svc.cluster.local:8000}
          ports:
            - {name: http, containerPort: 8080}
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
          readinessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 5
          resources:
            requests: {cpu: 50m, memory: 64Mi}
            limits: {cpu: 500m, memory: 128Mi}
---
apiVersion: v1
kind: Service
metadata:
  name: web
  labels: {app.kubernetes.io/name: web, app.kubernetes.io/part-of: neckhead}
spec:
  selector: {app.kubernetes.io/name: web}
  ports:
    - {name: http, port: 80, targetPort: http}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: web
  labels: {app.kubernetes.io/name: web, app.kubernetes.io/part-of: neckhead}
spec:
  minAvailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: web}
