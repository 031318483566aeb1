# VTONShoes behind Envoy (v3 API): the same as deploy/nginx, for Kubernetes. Envoy
# resolves the headless Service (deploy/k8s/vton-server.yaml) to every ready pod and
# balances each gRPC stream (least requests), upgrades /v1/session to a WebSocket, and
# holds the TLS certificate. Not run by the tests (no Envoy in Debian 12):
# tests/deploy/deploy_files_test.py checks its structure; deploy/README.md compares.
static_resources:
  listeners:
    - name: grpc
      address: {socket_address: {address: 0.0.0.0, port_value: 50051}}
      filter_chains:
        - transport_socket:
            name: envoy.transport_sockets.tls
            typed_config:
              "@type": type.googleapis.com/envoy.extensions.transport_sockets.tls.v3.DownstreamTlsContext
              common_tls_context:
                alpn_protocols: [h2]
                tls_certificates:
                  - certificate_chain: {filename: /etc/vton/tls/tls.crt}
                    private_key: {filename: /etc/vton/tls/tls.key}
          filters:
            - name: envoy.filters.network.http_connection_manager
              typed_config:
                "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
                stat_prefix: vton_grpc
                codec_type: HTTP2
                # Hours-long streams: no stream timeout; the replica's idle timeout ends silent ones.
                stream_idle_timeout: 3600s
                common_http_protocol_options: {idle_timeout: 3600s}
                http2_protocol_options:
                  max_concurrent_streams: 1000
                  connection_keepalive: {interval: 30s, timeout: 10s}
                route_config:
                  virtual_hosts:
                    - name: vton
                      domains: ["*"]
                      routes:
                        - match: {prefix: /}
                          route:
                            cluster: vton_grpc
                            timeout: 0s          # streams, not requests
                            # A stream whose replica refused it before answering moves on.
                            retry_policy: {retry_on: "connect-failure,refused-stream,unavailable", num_retries: 2}
                http_filters:
                  - name: envoy.filters.http.router
                    typed_config:
                      "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router
    - name: web
      address: {socket_address: {address: 0.0.0.0, port_value: 443}}
      filter_chains:
        - transport_socket:
            name: envoy.transport_sockets.tls
            typed_config:
              "@type": type.googleapis.com/envoy.extensions.transport_sockets.tls.v3.DownstreamTlsContext
              common_tls_context:
                alpn_protocols: [http/1.1]
                tls_certificates:
                  - certificate_chain: {filename: /etc/vton/tls/tls.crt}
                    private_key: {filename: /etc/vton/tls/tls.key}
          filters:
            - name: envoy.filters.network.http_connection_manager
              typed_config:
                "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
                stat_prefix: vton_web
                upgrade_configs: [{upgrade_type: websocket}]
                stream_idle_timeout: 3600s
                route_config:
                  virtual_hosts:
                    - name: vton_web
                      domains: ["*"]
                      routes:
                        - match: {prefix: /v1/session}
                          route: {cluster: vton_web, timeout: 0s}
                        - match: {prefix: /}
                          route: {cluster: vton_web, timeout: 15s}
                http_filters:
                  - name: envoy.filters.http.router
                    typed_config:
                      "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router
  clusters:
    - name: vton_grpc
      type: STRICT_DNS
      lb_policy: LEAST_REQUEST
      dns_refresh_rate: 5s
      typed_extension_protocol_options:
        envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
          "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
          explicit_http_config:
            http2_protocol_options:
              connection_keepalive: {interval: 30s, timeout: 10s}
      # A replica that is gone (killed, draining) is ejected at once: its streams end,
      # their clients reconnect, and the new streams go to the others.
      outlier_detection: {consecutive_5xx: 1, consecutive_gateway_failure: 1, interval: 2s, base_ejection_time: 10s}
      health_checks:
        - timeout: 1s
          interval: 2s
          unhealthy_threshold: 1
          healthy_threshold: 2
          http_health_check: {path: /readyz}
          always_log_health_check_failures: true
      load_assignment:
        cluster_name: vton_grpc
        endpoints:
          - lb_endpoints:
              # /readyz is on the metrics port (health_check_config.port_value).
              - endpoint:
                  address: {socket_address: {address: vton-server.default.svc.cluster.local, port_value: 50051}}
                  health_check_config: {port_value: 9464}
    - name: vton_web
      type: STRICT_DNS
      lb_policy: LEAST_REQUEST
      dns_refresh_rate: 5s
      health_checks:
        - timeout: 1s
          interval: 2s
          unhealthy_threshold: 1
          healthy_threshold: 2
          http_health_check: {path: /readyz}
      load_assignment:
        cluster_name: vton_web
        endpoints:
          - lb_endpoints:
              - endpoint:
                  address: {socket_address: {address: vton-server.default.svc.cluster.local, port_value: 8080}}
                  health_check_config: {port_value: 9464}
