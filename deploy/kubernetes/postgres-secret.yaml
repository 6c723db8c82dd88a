# The store URL (PostgreSQL 15, not deployed here) and the admin key, which
# the query nodes need to listen on 0.0.0.0. Replace both placeholders before
# applying, or create the Secret another way (sealed-secrets, an operator's
# generated credentials...). URL-encode special characters in the password.
apiVersion: v1
kind: Secret
metadata:
  name: heatseek
type: Opaque
stringData:
  store-url: postgres://heatseek:CHANGE-ME@postgres.example.com:5432/heatseek
  admin-key: CHANGE-ME-TOO
