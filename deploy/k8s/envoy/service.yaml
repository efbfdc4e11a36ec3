apiVersion: v1
kind: Service
metadata:
  name: persona-envoy
  labels:
    app.kubernetes.io/name: persona-envoy
    app.kubernetes.io/part-of: persona-serve
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: persona-envoy
  ports:
  - name: grpc
    port: 8080
    targetPort: grpc
    protocol: TCP
    appProtocol: kubernetes.io/h2c
  - name: ops
    port: 8081
    targetPort: ops
    protocol: TCP
    appProtocol: http
