# Processing workers (KinematicsNet → physics → analysis), one run at a time each, on the
# grip.runs queue (and the watchdog's grip.maintenance). KEDA sets the replica count from the
# queue's length (scaling.yaml). SIGTERM is Celery's warm shutdown: the run in hand finishes
# first, so the grace period covers the longest run; a worker killed anyway has its run
# redelivered (late acks) and taken over once its heartbeat is stale.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: grip-worker
  labels:
    app.kubernetes.io/name: grip
    app.kubernetes.io/component: worker
spec:
  replicas: 1
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: grip
      app.kubernetes.io/component: worker
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: grip
        app.kubernetes.io/component: worker
    spec:
      serviceAccountName: grip
      terminationGracePeriodSeconds: 1800
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: worker
          image: grip-platform
          command: ["grip", "worker", "--concurrency", "1", "--no-beat",
                    "--queues", "runs,maintenance"]
          envFrom:
            - configMapRef:
                name: grip-config
            - secretRef:
                name: grip-secrets
          livenessProbe:  # the worker answers Celery's remote-control ping
            exec:
              command: ["sh", "-c", "celery -A workers.celery_app:app inspect ping --timeout 10 | grep -q \"@$HOSTNAME\""]
            initialDelaySeconds: 60
            periodSeconds: 60
            timeoutSeconds: 30
            failureThreshold: 3
          resources:
            requests:
              cpu: "1"
              memory: 640Mi
            limits:  # a 30 min session peaks at 0.5 GiB (grip bench process --minutes 30)
              cpu: "1"
              memory: 3Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: var
              mountPath: /var/lib/grip
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: var
          emptyDir:
            sizeLimit: 256Mi
        - name: tmp  # the session and the result archive while they move to and from S3, and
          emptyDir:  # KinematicsNet's spilled outputs and the RESULT's per-frame arrays (mapped);
            # 30 min: 175 MiB, 87 MiB, ~106 MiB and ~103 MiB
            sizeLimit: 2Gi
