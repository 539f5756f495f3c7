# Training runs (torch; one run at a time per pod), scaled by KEDA on the train queue's Redis list.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: train-worker
  labels: {app.kubernetes.io/name: train-worker, app.kubernetes.io/part-of: neckhead}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: train-worker}
  template:
    metadata:
      labels: {app.kubernetes.io/name: train-worker, app.kubernetes.io/part-of: neckhead, neckhead.io/redis-client: "true"}
    spec:
      # The train worker's soft shutdown is short (NECKHEAD_TRAIN_SOFT_SHUTDOWN_TIMEOUT_S, 5 s): an interrupted run
      # is requeued and resumes from its last checkpoint; the grace period exceeds it with room for the checkpoint.
      terminationGracePeriodSeconds: 30
      securityContext: {runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001}
      containers:
        - name: worker
          image: neckhead-trainer:latest
          args: ["worker", "--queue", "train", "--loglevel", "INFO"]
          env:
            - {name: NECKHEAD_ENV, value: prod}
            - name: NECKHEAD_REDIS_PASSWORD
              valueFrom: {secretKeyRef: {name: neckhead-secrets, key: redis-password}}
            - {name: NECKHEAD_BROKER_URL, value: "redis://neckhead:$(NECKHEAD_REDIS_PASSWORD)@redis:6379/0"}
            - {name: NECKHEAD_TRAIN_SOFT_SHUTDOWN_TIMEOUT_S, value: "5"}
          readinessProbe:
            exec: {command: ["neckhead", "worker", "--queue", "train", "--check"]}
            initialDelaySeconds: 20
            periodSeconds: 15
            timeoutSeconds: 10
          resources:
            requests: {cpu: "4", memory: 4Gi}
            limits: {cpu: "4", memory: 8Gi}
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
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: train-worker
  labels: {app.kubernetes.io/name: train-worker, app.kubernetes.io/part-of: neckhead}
spec:
  maxUnavailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: train-worker}
---
# As for the farm (datagen-worker.yaml): the list neckhead.train holds only queued runs, a run in flight is held
# by its worker and is not in the list, so no scale to zero: a scaler that only sees the list would kill a busy
# worker mid-run. One queued run per extra worker; slow scale-down, one pod at a time.
apiVersion: keda.sh/v1alpha1
kind: ScaledObject
metadata:
  name: train-worker
  labels: {app.kubernetes.io/name: train-worker, app.kubernetes.io/part-of: neckhead}
spec:
  scaleTargetRef: {name: train-worker}
  minReplicaCount: 1
  maxReplicaCount: 4
  pollingInterval: 15
  cooldownPeriod: 600
  advanced:
    horizontalPodAutoscalerConfig:
      behavior:
        scaleDown:
          stabilizationWindowSeconds: 900
          policies:
            - {type: Pods, value: 1, periodSeconds: 300}
  triggers:
    - type: redis
      metadata:
        address: redis.neckhead.svc.cluster.local:6379
        username: neckhead
        databaseIndex: "0"
        listName: neckhead.train
        listLength: "1"
      authenticationRef: {name: neckhead-redis}
