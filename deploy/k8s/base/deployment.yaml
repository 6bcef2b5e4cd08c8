apiVersion: apps/v1
kind: Deployment
metadata:
  name: gaitq
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/component: server
  template:
    metadata:
      labels:
        app.kubernetes.io/component: server
    spec:
      serviceAccountName: gaitq
      automountServiceAccountToken: false
      # preStop 10 + drain 20 + final saves 15.
      terminationGracePeriodSeconds: 45
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: gaitq
          image: localhost/gaitq:latest
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: gaitq
          env:
            - name: GAITQ_SERVER_ID
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            # Where the other replicas reach this one, to relay watches of
            # the sessions streaming here.
            - name: POD_IP
              valueFrom:
                fieldRef:
                  fieldPath: status.podIP
            - name: GAITQ_ADVERTISE_ADDR
              value: "$(POD_IP):50051"
            - name: GAITQ_DATABASE_URL
              valueFrom:
                secretKeyRef:
                  name: gaitq-db-app
                  key: uri
            # TLS to PostgreSQL, verifying the cluster's certificate.
            - name: PGSSLMODE
              value: verify-full
            - name: PGSSLROOTCERT
              value: /etc/gaitq/db-ca/ca.crt
            - name: GAITQ_LOG_KEY
              valueFrom:
                secretKeyRef:
                  name: gaitq-log-key
                  key: key
          ports:
            - name: grpc
              containerPort: 50051
            - name: ops
              containerPort: 8081
            - name: metrics
              containerPort: 9464
          startupProbe:
            grpc:
              port: 8081
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 8081
              service: gaitq.v1.GaitService
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 8081
            periodSeconds: 10
            failureThreshold: 3
          lifecycle:
            preStop:
              sleep:
                seconds: 10
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tls
              mountPath: /etc/gaitq/tls
              readOnly: true
            - name: client-ca
              mountPath: /etc/gaitq/client-ca
              readOnly: true
            - name: jwks
              mountPath: /etc/gaitq/jwks
              readOnly: true
            - name: db-ca
              mountPath: /etc/gaitq/db-ca
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tls
          secret:
            secretName: gaitq-tls
        - name: client-ca
          secret:
            secretName: gaitq-client-ca
        - name: jwks
          configMap:
            name: gaitq-jwks
        - name: db-ca
          secret:
            secretName: gaitq-db-ca
            # The single-node overlay has no PostgreSQL.
            optional: true
            items:
              - key: ca.crt
                path: ca.crt
        - name: tmp
          emptyDir: {}
