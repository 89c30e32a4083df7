# Production: namespace grip, the managed services' endpoints and subnets, room to scale.
# Render: kubectl kustomize infra/k8s/overlays/production. Apply (after the Secret, see
# infra/k8s/secrets.env.example): kubectl apply -k infra/k8s/overlays/production
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: grip

resources:
  - namespace.yaml
  - ../../base

images:
  - name: grip-platform
    newName: registry.internal/grip/grip-platform
    newTag: 0.1.0

# a clinic's runs in the broker or running at once: the workers that are always up
# (grip-worker's minReplicaCount, scaling.yaml), so another clinic's run waits at most one run
configMapGenerator:
  - name: grip-config
    behavior: merge
    literals:
      - GRIP_TENANT_MAX_IN_FLIGHT=2

patches:
  - path: external-services.yaml
  - path: scaling.yaml
  # the managed services' subnets in this VPC (the database and Redis; S3 through its VPC
  # endpoint's prefix)
  - target:
      kind: NetworkPolicy
      name: grip-database-clients
    patch: |-
      - op: replace
        path: /spec/egress/0/to/0/ipBlock/cidr
        value: 10.40.10.0/24
  - target:
      kind: NetworkPolicy
      name: grip-redis-clients
    patch: |-
      - op: replace
        path: /spec/egress/0/to/0/ipBlock/cidr
        value: 10.40.20.0/24
