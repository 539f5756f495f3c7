# The neckhead stack on Kubernetes: `kubectl apply -k infra/k8s/overlays/dev` (validated in `make test`:
# tests/unit/infra/test_k8s.py renders this and checks every object against the Kubernetes schemas and KEDA's).
# Needs KEDA (keda.sh/v1alpha1) in the cluster and one Secret created out of band, never committed:
#   kubectl -n neckhead create secret generic neckhead-secrets --from-literal=redis-password=$(openssl rand -hex 24) \
#     --from-literal=api-key=$(openssl rand -hex 24) --from-literal=sim-token=$(openssl rand -hex 24)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: neckhead
resources:
  - storage.yaml
  - redis.yaml
  - datagen-worker.yaml
  - train-worker.yaml
  - inference.yaml
  - simulation.yaml
  - console.yaml
  - web.yaml
