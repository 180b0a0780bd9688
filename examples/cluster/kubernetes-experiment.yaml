# An experiment spread over a Kubernetes Indexed Job (not run here: no cluster on these
# machines). Pod I of the Job's `completions` runs shard I/N of the experiment's (algorithm,
# run) pairs (JOB_COMPLETION_INDEX is I, set by Kubernetes in an Indexed Job; SHARDS below must
# be the Job's `completions`), each with the seed it has in the whole experiment, into
# /results/shard-I/ on a volume every pod mounts (ReadWriteMany). The report of the whole
# experiment reads the shards' parent folder once every pod has succeeded:
#
#   kubectl apply -f examples/cluster/kubernetes-experiment.yaml
#   kubectl wait --for=condition=complete job/sgim-experiment --timeout=2h
#   kubectl apply -f examples/cluster/kubernetes-report.yaml
#
# The image is the repository's Dockerfile (`docker build -t REGISTRY/sgim .`, pushed where the
# cluster pulls from); it runs as its own user, uid 1000 (fsGroup lets it write the volume).
apiVersion: batch/v1
kind: Job
metadata:
  name: sgim-experiment
spec:
  completionMode: Indexed
  completions: 10
  parallelism: 10
  backoffLimit: 3
  template:
    spec:
      restartPolicy: Never
      securityContext:
        runAsUser: 1000
        runAsGroup: 1000
        fsGroup: 1000
      containers:
        - name: shard
          image: REGISTRY/sgim:latest
          env:
            - name: SHARDS
              value: "10" # = completions
            - name: EXPERIMENT
              value: configs/experiments/paper-simulation.toml
          command: ["sh", "-c"]
          args:
            - exec sgim experiment "$EXPERIMENT" --shard "$JOB_COMPLETION_INDEX/$SHARDS"
              --out "/results/shard-$JOB_COMPLETION_INDEX" --no-record
          resources:
            requests: { cpu: "2", memory: 4Gi }
            limits: { cpu: "2", memory: 4Gi }
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: sgim-results
