# prometheus-adapter rules: exposes vton_sessions per pod as the custom metric the
# HorizontalPodAutoscaler of vton-server.yaml reads.
rules:
  - seriesQuery: 'vton_sessions{namespace!="",pod!=""}'
    resources:
      overrides:
        namespace: {resource: namespace}
        pod: {resource: pod}
    name:
      matches: "vton_sessions"
      as: "vton_sessions"
    metricsQuery: 'avg_over_time(vton_sessions{<<.LabelMatchers>>}[1m])'
