# VTONShoes on Kubernetes: the replicas (Deployment), how streams reach them (a headless
# Service, so that the balancer sees every pod and spreads streams, not connections),
# how many may be down at once (PodDisruptionBudget) and how many run (autoscaling on
# the sessions each holds). deploy/README.md explains the choices.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: vton-server
  labels: {app: vton-server}
spec:
  replicas: 3
  selector:
    matchLabels: {app: vton-server}
  strategy:
    type: RollingUpdate
    rollingUpdate: {maxUnavailable: 0, maxSurge: 1}
  template:
    metadata:
      labels: {app: vton-server}
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM drains (drain-timeout-s 10) after preStop's pause; leave room for both.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: vton-server
          image: vtonshoes/server:0.1.0   # deploy/container/Dockerfile
          args: ["--server-id", "$(POD_NAME)", "--max-sessions", "24"]
          env:
            - name: POD_NAME
              valueFrom: {fieldRef: {fieldPath: metadata.name}}
            - name: MESA_SHADER_CACHE_DISABLE   # the root filesystem is read-only
              value: "true"
          ports:
            - {name: grpc, containerPort: 50051}
            - {name: web, containerPort: 8080}
            - {name: metrics, containerPort: 9464}
          # Ready once the models are loaded; not ready while draining (503), so the
          # balancer sends no new stream to a replica that is going away.
          readinessProbe:
            httpGet: {path: /readyz, port: metrics}
            periodSeconds: 2
            failureThreshold: 1
          livenessProbe:
            httpGet: {path: /healthz, port: metrics}
            periodSeconds: 10
            failureThreshold: 3
          startupProbe:
            httpGet: {path: /healthz, port: metrics}
            periodSeconds: 1
            failureThreshold: 60
          lifecycle:
            # Endpoints are removed asynchronously: keep serving a few seconds after the
            # pod is marked terminating, then SIGTERM drains the open sessions.
            preStop:
              exec: {command: ["/bin/sleep", "5"]}
          resources:
            # 2 cores hold about 24 sessions at 15 fps (README figures, AMD EPYC).
            requests: {cpu: "2", memory: 1Gi}
            limits: {cpu: "2", memory: 2Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
---
# Headless: DNS returns every ready pod, so Envoy or nginx (deploy/envoy, deploy/nginx)
# balance each Session stream on its own. A ClusterIP Service would balance TCP
# connections, and one HTTP/2 connection carries many streams to one pod.
apiVersion: v1
kind: Service
metadata:
  name: vton-server
  labels: {app: vton-server}
spec:
  clusterIP: None
  selector: {app: vton-server}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc, appProtocol: grpc}
    - {name: web, port: 8080, targetPort: web, appProtocol: http}
    - {name: metrics, port: 9464, targetPort: metrics}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: vton-server
spec:
  maxUnavailable: 1
  selector:
    matchLabels: {app: vton-server}
---
# Scale on the sessions each replica holds (vton_sessions, through the Prometheus adapter
# as a pods metric), not on CPU: a replica at 16 of its 24 sessions gets company.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: vton-server
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: vton-server}
  minReplicas: 3
  maxReplicas: 30
  metrics:
    - type: Pods
      pods:
        metric: {name: vton_sessions}
        target: {type: AverageValue, averageValue: "16"}
  behavior:
    scaleDown:
      # Sessions last minutes; scaling down ends them (they reconnect): slowly.
      stabilizationWindowSeconds: 600
      policies: [{type: Pods, value: 1, periodSeconds: 120}]
