# A development cluster: its own namespace, one replica of each server, at most two workers per queue, the
# fault-injection knob allowed (NECKHEAD_ENV=dev on the workers). The Secret is still created out of band:
#   kubectl -n neckhead-dev create secret generic neckhead-secrets --from-literal=redis-password=$(openssl rand -hex 24) \
#     --from-literal=api-key=$(openssl rand -hex 24) --from-literal=sim-token=$(openssl rand -hex 24)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: neckhead-dev
resources:
  - ../../base
patches:
  - target: {kind: Deployment, name: inference}
    patch: |-
      - {op: replace, path: /spec/replicas, value: 1}
  - target: {kind: PodDisruptionBudget, name: inference}
    patch: |-
      - {op: replace, path: /spec/minAvailable, value: 0}
  - target: {kind: Deployment, name: web}
    patch: |-
      - {op: replace, path: /spec/replicas, value: 1}
      - {op: replace, path: /spec/template/spec/containers/0/env/0/value, value: "simulation.neckhead-dev.svc.cluster.local:8100"}
      - {op: replace, path: /spec/template/spec/containers/0/env/1/value, value: "console.neckhead-dev.svc.cluster.local:8090"}
      - {op: replace, path: /spec/template/spec/containers/0/env/2/value, value: "inference.neckhead-dev.svc.cluster.local:8000"}
  - target: {kind: PodDisruptionBudget, name: web}
    patch: |-
      - {op: replace, path: /spec/minAvailable, value: 0}
  - target: {kind: Deployment, name: datagen-worker}
    patch: |-
      - {op: replace, path: /spec/template/spec/containers/0/env/0/value, value: dev}
      - {op: replace, path: /spec/template/spec/containers/0/resources/requests/cpu, value: "1"}
  - target: {kind: Deployment, name: train-worker}
    patch: |-
      - {op: replace, path: /spec/template/spec/containers/0/env/0/value, value: dev}
      - {op: replace, path: /spec/template/spec/containers/0/resources/requests/cpu, value: "2"}
  - target: {kind: ScaledObject, name: datagen-worker}
    patch: |-
      - {op: replace, path: /spec/maxReplicaCount, value: 2}
      - {op: replace, path: /spec/triggers/0/metadata/address, value: "redis.neckhead-dev.svc.cluster.local:6379"}
  - target: {kind: ScaledObject, name: train-worker}
    patch: |-
      - {op: replace, path: /spec/maxReplicaCount, value: 2}
      - {op: replace, path: /spec/triggers/0/metadata/address, value: "redis.neckhead-dev.svc.cluster.local:6379"}
