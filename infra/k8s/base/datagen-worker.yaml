# The data farm's workers: pose shards (MuJoCo, no torch), scaled by KEDA on the length of the Celery queue.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: datagen-worker
  labels: {app.kubernetes.io/name: datagen-worker, app.kubernetes.io/part-of: neckhead}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: datagen-worker}
  template:
    metadata:
      labels: {app.kubernetes.io/name: datagen-worker, app.kubernetes.io/part-of: neckhead, neckhead.io/redis-client: "true"}
    spec:
      # On SIGTERM (remapped to Celery's soft shutdown) running shards get NECKHEAD_SOFT_SHUTDOWN_TIMEOUT_S (60 s)
      # to finish, then are requeued: the grace period must exceed it, or the kubelet kills the worker mid-shard.
      terminationGracePeriodSeconds: 90
      securityContext: {runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001}
      containers:
        - name: worker
          image: neckhead-datagen:latest
          args: ["worker", "--queue", "datagen", "--concurrency", "2", "--loglevel", "INFO"]
          env:
            - {name: NECKHEAD_ENV, value: prod}
            - name: NECKHEAD_REDIS_PASSWORD
              valueFrom: {secretKeyRef: {name: neckhead-secrets, key: redis-password}}
            - {name: NECKHEAD_BROKER_URL, value: "redis://neckhead:$(NECKHEAD_REDIS_PASSWORD)@redis:6379/0"}
            - {name: NECKHEAD_SOFT_SHUTDOWN_TIMEOUT_S, value: "60"}
          # Ready once this pod's pool processes heartbeat (the model is built: ready means warm). No liveness
          # probe: the check needs Redis, and a Redis outage must not restart every worker (Celery reconnects).
          readinessProbe:
            exec: {command: ["neckhead", "worker", "--queue", "datagen", "--check"]}
            initialDelaySeconds: 10
            periodSeconds: 15
            timeoutSeconds: 10
          resources:
            requests: {cpu: "2", memory: 1Gi}
            limits: {cpu: "2", memory: 2Gi}
          volumeMounts:
            - {name: datasets, mountPath: /data}
      volumes:
        - name: datasets
          persistentVolumeClaim: {claimName: datasets}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: datagen-worker
  labels: {app.kubernetes.io/name: datagen-worker, app.kubernetes.io/part-of: neckhead}
spec:
  maxUnavailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: datagen-worker}
---
# KEDA scales the workers on the Celery queue's Redis list (a list named after the queue, neckhead.datagen).
# Workers prefetch 1 (worker_prefetch_multiplier=1, acks_late), so queued work stays in the list where KEDA sees it.
# No scale to zero: in-flight tasks are not in the list (a worker holds them, unacknowledged), so a scaler that only
# sees the list would read an empty queue while a shard is in flight and kill a busy worker. minReplicaCount 1 keeps
# one worker, and scale-down is slow and one pod at a time (each pod drains within its grace period).
apiVersion: keda.sh/v1alpha1
kind: ScaledObject
metadata:
  name: datagen-worker
  labels: {app.kubernetes.io/name: datagen-worker, app.kubernetes.io/part-of: neckhead}
spec:
  scaleTargetRef: {name: datagen-worker}
  minReplicaCount: 1
  maxReplicaCount: 16
  pollingInterval: 15
  cooldownPeriod: 300
  advanced:
    horizontalPodAutoscalerConfig:
      behavior:
        scaleDown:
          stabilizationWindowSeconds: 600
          policies:
            - {type: Pods, value: 1, periodSeconds: 120}
  triggers:
    - type: redis
      metadata:
        address: redis.neckhead.svc.cluster.local:6379
        username: neckhead
        databaseIndex: "0"
        listName: neckhead.datagen
        listLength: "4"
      authenticationRef: {name: neckhead-redis}
---
# KEDA's credentials for Redis: the app user's password from the same Secret (no literal secret here).
apiVersion: keda.sh/v1alpha1
kind: TriggerAuthentication
metadata:
  name: neckhead-redis
  labels: {app.kubernetes.io/part-of: neckhead}
spec:
  secretTargetRef:
    - {parameter: password, name: neckhead-secrets, key: redis-password}
