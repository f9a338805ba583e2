"""The pipeline stages over manifests, the results store, sharding and backends."""
