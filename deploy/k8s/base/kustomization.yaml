apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: gaitq
labels:
  - pairs:
      app.kubernetes.io/name: gaitq
    includeSelectors: true
resources:
  - serviceaccount.yaml
  - configmap.yaml
  - deployment.yaml
  - service.yaml
  - pdb.yaml
  - hpa.yaml
  - networkpolicy.yaml
  - postgres-cnpg.yaml
