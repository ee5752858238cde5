# roomtrace on Kubernetes: daemons on one PostgreSQL queue (the database is yours: a
# managed one or an operator's), a ReadWriteMany volume as the shared data root, readiness
# on /readyz (a daemon whose database is away leaves the Service until it is back).
#   kubectl create secret generic roomtrace \
#     --from-literal=store='postgresql://USER:PASSWORD@HOST:5432/roomtrace' \
#     --from-literal=config.json='{"workers": 1, "tokens": [{"tenant": "acme", "sha256": "<sha256 of the token>"}]}'
#   kubectl apply -f deploy/k8s/roomtrace.yaml
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: roomtrace-data
spec:
  accessModes: ["ReadWriteMany"]   # NFS, CephFS, EFS, Azure Files ...: every pod mounts it
  resources:
    requests:
      storage: 200Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: roomtrace
  labels: {app: roomtrace}
spec:
  replicas: 2
  selector:
    matchLabels: {app: roomtrace}
  template:
    metadata:
      labels: {app: roomtrace}
    spec:
      terminationGracePeriodSeconds: 40   # SIGTERM: running jobs go back to the queue
      containers:
        - name: roomtrace
          image: roomtrace:latest             # or your registry's REGISTRY/roomtrace:TAG
          imagePullPolicy: IfNotPresent       # :latest is otherwise pulled on every start, and a local image is in no registry
          args: ["serve", "--data", "/data", "--config", "/etc/roomtrace/config.json", "--listen", "0.0.0.0:8080"]
          command: ["/usr/local/bin/roomtrace"]
          env:
            - name: ROOMTRACE_STORE
              valueFrom: {secretKeyRef: {name: roomtrace, key: store}}
            - name: ROOMTRACE_LEASE_S
              value: "30"
          ports:
            - {name: http, containerPort: 8080}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: {cpu: "2", memory: 4Gi}
            limits: {memory: 16Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
            - {name: config, mountPath: /etc/roomtrace, readOnly: true}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: roomtrace-data}
        - name: config
          secret:
            secretName: roomtrace
            items: [{key: config.json, path: config.json}]
---
apiVersion: v1
kind: Service
metadata:
  name: roomtrace
spec:
  selector: {app: roomtrace}
  ports:
    - {name: http, port: 80, targetPort: http}
