# Shared storage of the farm, the trainer and the registry (ReadWriteMany: every worker writes shards, every
# server reads models). With datasets on S3 (s3:// URLs, the `s3` extra), only the registry needs this.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: datasets
  labels: {app.kubernetes.io/part-of: neckhead}
spec:
  accessModes: [ReadWriteMany]
  resources: {requests: {storage: 50Gi}}
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: models
  labels: {app.kubernetes.io/part-of: neckhead}
spec:
  accessModes: [ReadWriteMany]
  resources: {requests: {storage: 5Gi}}
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: runs
  labels: {app.kubernetes.io/part-of: neckhead}
spec:
  accessModes: [ReadWriteMany]
  resources: {requests: {storage: 20Gi}}
