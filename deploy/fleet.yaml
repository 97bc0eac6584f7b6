# An Agones Fleet of springlock relays. Each game server is one springlock-server process
# hosting many matches; see deploy/README.md for how the game's backend routes matches to it.
#   kubectl create secret generic springlock --from-literal=secret="$(openssl rand -hex 32)"
#   kubectl apply -f deploy/fleet.yaml
apiVersion: agones.dev/v1
kind: Fleet
metadata:
  name: springlock
spec:
  replicas: 2
  # Fill the busiest servers first, so that scaling down empties the others.
  scheduling: Packed
  template:
    metadata:
      labels:
        app: springlock
    spec:
      ports:
        # TCP players on TCP, QUIC players on UDP: one host port for both protocols, so
        # either reaches the server at the address its allocation names.
        - name: relay
          portPolicy: Dynamic
          containerPort: 7777
          protocol: TCPUDP
      health:
        # The server pings Health every 2 s.
        initialDelaySeconds: 5
        periodSeconds: 5
        failureThreshold: 3
      template:
        metadata:
          annotations:
            prometheus.io/scrape: "true"
            prometheus.io/port: "9090"
            prometheus.io/path: /metrics
        spec:
          # Above the drain timeout (deploy/springlock.toml), so running matches can finish.
          terminationGracePeriodSeconds: 330
          containers:
            - name: springlock-server
              image: springlock-server:latest
              args: ["--agones"]
              env:
                - name: SPRINGLOCK_SECRET
                  valueFrom:
                    secretKeyRef:
                      name: springlock
                      key: secret
                # QUIC presents the relay's certificate. Without one, each server makes its
                # own at start and logs its fingerprint for clients to pin (a test fleet's
                # way). With a real one, from `kubectl create secret tls springlock-tls ...`,
                # mounted as below:
                # - name: SPRINGLOCK_CERT
                #   value: /etc/springlock/tls/tls.crt
                # - name: SPRINGLOCK_KEY
                #   value: /etc/springlock/tls/tls.key
              # volumeMounts:
              #   - name: tls
              #     mountPath: /etc/springlock/tls
              #     readOnly: true
              ports:
                - name: admin
                  containerPort: 9090
              readinessProbe:
                httpGet:
                  path: /readyz
                  port: admin
                periodSeconds: 5
              resources:
                requests:
                  cpu: "1"
                  memory: 256Mi
                limits:
                  memory: 1Gi
          # volumes:
          #   - name: tls
          #     secret:
          #       secretName: springlock-tls
