# Redis: the farm's broker (both queues), result backend and bookkeeping. One replica (Recreate: never two on one
# AOF), its data on a volume (AOF on), the app's ACL user's password from the Secret, reachable only from the
# app's pods and KEDA's operator (the NetworkPolicy below). The config and the entrypoint are infra/redis.conf and
# infra/redis-entrypoint.sh, byte for byte (a test holds them equal).
apiVersion: v1
kind: ConfigMap
metadata:
  name: redis-config
  labels: {app.kubernetes.io/name: redis, app.kubernetes.io/part-of: neckhead}
data:
  redis.conf: |
    # Redis for the farm (both queues: datagen and train), the result backend, progress and the train runs' bookkeeping.
    # Hardened: protected mode on, the `default` user off, one ACL user for the app whose password comes from the
    # environment (infra/redis-entrypoint.sh writes the ACL file at start; Kubernetes mounts the same from a Secret).
    # Listens on every interface of its container or pod only: never published to the host (compose), reachable only
    # from the app's pods (the NetworkPolicy in infra/k8s).
    bind 0.0.0.0
    protected-mode yes
    port 6379
    aclfile /run/redis/users.acl
    # AOF on: a restart keeps the queued tasks and the train runs' state (storage stays the source of truth for shards:
    # `neckhead datagen resume` re-enqueues what storage lacks). No RDB snapshots.
    dir /data
    appendonly yes
    appendfsync everysec
    save ""
    # A broker must never drop keys: a full Redis refuses writes (the farm retries) instead of evicting queued tasks.
    maxmemory-policy noeviction
  redis-entrypoint.sh: |
    #!/bin/sh
    # Writes the ACL file from the environment, then starts Redis. The password never appears on a command line:
    #   NECKHEAD_REDIS_USER (default neckhead), NECKHEAD_REDIS_PASSWORD (required, at least 16 characters).
    # The app's user may do what Celery, kombu and the farm need; the admin commands (CONFIG, SHUTDOWN, ACL, DEBUG,
    # FLUSHALL, ...) are not for it. The `default` user is off, so a client without credentials gets nothing.
    set -eu
    user="${NECKHEAD_REDIS_USER:-neckhead}"
    password="${NECKHEAD_REDIS_PASSWORD:-}"
    if [ "${#password}" -lt 16 ]; then
        echo "redis-entrypoint: NECKHEAD_REDIS_PASSWORD must be set to at least 16 random characters" >&2
        exit 1
    fi
    acl_dir="${NECKHEAD_REDIS_ACL_DIR:-/run/redis}"
    mkdir -p "$acl_dir"
    umask 077
    printf 'user default off\nuser %s on >%s ~* &* +@all -@admin -@dangerous +info +client|setname +client|id +client|info +client|list\n' \
        "$user" "$password" > "$acl_dir/users.acl"
    exec redis-server "${NECKHEAD_REDIS_CONF:-/usr/local/etc/redis/redis.conf}" --aclfile "$acl_dir/users.acl" "$@"
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: redis-data
  labels: {app.kubernetes.io/name: redis, app.kubernetes.io/part-of: neckhead}
spec:
  accessModes: [ReadWriteOnce]
  resources: {requests: {storage: 4Gi}}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: redis
  labels: {app.kubernetes.io/name: redis, app.kubernetes.io/part-of: neckhead}
spec:
  replicas: 1
  strategy: {type: Recreate}
  selector:
    matchLabels: {app.kubernetes.io/name: redis}
  template:
    metadata:
      labels: {app.kubernetes.io/name: redis, app.kubernetes.io/part-of: neckhead}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 999, fsGroup: 999}
      containers:
        - name: redis
          image: redis:7.0-alpine
          command: ["/bin/sh", "/etc/neckhead/redis-entrypoint.sh"]
          env:
            - name: NECKHEAD_REDIS_PASSWORD
              valueFrom: {secretKeyRef: {name: neckhead-secrets, key: redis-password}}
            - name: NECKHEAD_REDIS_CONF
              value: /etc/neckhead/redis.conf
          ports:
            - {name: redis, containerPort: 6379}
          # REDISCLI_AUTH: the password reaches redis-cli through its environment, never its command line.
          livenessProbe:
            tcpSocket: {port: redis}
            periodSeconds: 10
            failureThreshold: 6
          readinessProbe:
            exec:
              command: ["/bin/sh", "-c", "REDISCLI_AUTH=\"$NECKHEAD_REDIS_PASSWORD\" redis-cli --no-auth-warning --user neckhead ping | grep -q PONG"]
            periodSeconds: 5
          resources:
            requests: {cpu: 100m, memory: 256Mi}
            limits: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - {name: config, mountPath: /etc/neckhead, readOnly: true}
            - {name: data, mountPath: /data}
            - {name: acl, mountPath: /run/redis}
      volumes:
        - name: config
          configMap: {name: redis-config}
        - name: data
          persistentVolumeClaim: {claimName: redis-data}
        - name: acl
          emptyDir: {medium: Memory, sizeLimit: 1Mi}
---
apiVersion: v1
kind: Service
metadata:
  name: redis
  labels: {app.kubernetes.io/name: redis, app.kubernetes.io/part-of: neckhead}
spec:
  selector: {app.kubernetes.io/name: redis}
  ports:
    - {name: redis, port: 6379, targetPort: redis}
---
# Only the app's pods (label neckhead.io/redis-client: "true") and KEDA's operator (it reads the queue lengths)
# reach Redis; everything else in the cluster is refused.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: redis-clients-only
  labels: {app.kubernetes.io/name: redis, app.kubernetes.io/part-of: neckhead}
spec:
  podSelector:
    matchLabels: {app.kubernetes.io/name: redis}
  policyTypes: [Ingress]
  ingress:
    - from:
        - podSelector:
            matchLabels: {neckhead.io/redis-client: "true"}
        - namespaceSelector:
            matchLabels: {kubernetes.io/metadata.name: keda}
          podSelector:
            matchLabels: {app: keda-operator}
      ports:
        - {protocol: TCP, port: 6379}
