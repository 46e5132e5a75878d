# Localize a week of recordings in 16 shards; each pod takes shard $JOB_COMPLETION_INDEX/16.
# The image holds omniloc (`cargo install --path .`); the volume holds the map, the manifest and
# the recordings, and receives the estimates.
apiVersion: batch/v1
kind: Job
metadata:
  name: omniloc-localize-week-48
spec:
  completions: 16
  parallelism: 16
  completionMode: Indexed
  backoffLimitPerIndex: 3
  maxFailedIndexes: 16
  podFailurePolicy:
    rules:
      # 65: a bad input; running it again fails again.
      - action: FailIndex
        onExitCodes:
          containerName: omniloc
          operator: In
          values: [65]
      # 75: worth retrying (counts against backoffLimitPerIndex).
      - action: Count
        onExitCodes:
          containerName: omniloc
          operator: In
          values: [75]
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: omniloc
          image: registry.example/omniloc:0.1.0
          resources:
            requests: { cpu: "2", memory: 2Gi }
          command: ["sh", "-c"]
          args:
            - >-
              omniloc localize /data/building.omap --manifest /data/week-48.txt
              --shard "$JOB_COMPLETION_INDEX/16" --out-dir /data/estimates --skip-existing
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: robot-recordings }
