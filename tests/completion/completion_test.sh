#!/usr/bin/env bash
# completion.bash: the bash completion of lidarctl and lidar-model (completion/) against
# the programs themselves.
#
# Usage: completion_test.sh COMPLETION_DIR BIN_DIR
#
# The completion derives its lists from the programs' --help at completion time, so the
# test does not compare it with a list of its own either. It checks it two ways:
#   against the help, read here with awk (another parser than the completion's): the
#     commands, their second words, each command's options, the a|b|c values, which
#     values are files;
#   against the program's behaviour: every word and option it offers is accepted (no
#     "unknown command", "unknown option", "not an option of ..."), and, for lidarctl,
#     every option a command accepts is offered (this is what catches the options that
#     fleet refuses, which its help does not show).
# The completion function is called the way bash calls it (COMP_WORDS, COMP_CWORD,
# COMP_LINE, COMP_POINT), once in a shell with bash-completion's helpers loaded (when
# /usr/share/bash-completion/bash_completion is there) and once without them, which the
# scripts must survive on their own.
# lidarctl never reaches a daemon here: LIDAR_FOCUSD_SOCKET and every PATH value name a
# socket that does not exist, and --tcp gets a value that is not HOST:PORT.
# Exit status: 0 pass, 1 fail, 77 skipped (a bash without associative arrays).

set -euo pipefail

if ((BASH_VERSINFO[0] < 4 || (BASH_VERSINFO[0] == 4 && BASH_VERSINFO[1] < 2))); then
    echo "completion.bash: skipped: bash ${BASH_VERSION} is older than 4.2"
    exit 77
fi

bash_completion=/usr/share/bash-completion/bash_completion

if [[ ${1-} != --run ]]; then
    if (($# != 2)); then
        echo "usage: completion_test.sh COMPLETION_DIR BIN_DIR" >&2
        exit 2
    fi
    status=0
    # Each mode in a shell of its own, so that bash-completion's functions do not leak into
    # the run without them.
    if [[ -r $bash_completion ]]; then
        bash "$0" --run bash-completion "$1" "$2" || status=1
    else
        echo "note: $bash_completion is missing; only the run without bash-completion"
    fi
    bash "$0" --run plain "$1" "$2" || status=1
    exit "$status"
fi

mode=$2
completion_dir=$(cd "$3" && pwd)
bin_dir=$(cd "$4" && pwd)
lidarctl=$bin_dir/lidarctl
model=$bin_dir/lidar-model
for program in "$lidarctl" "$model"; do
    if [[ ! -x $program ]]; then
        echo "FAIL: $program is missing (build the tree first)"
        exit 1
    fi
done

scratch=$(mktemp -d "${TMPDIR:-/tmp}/lidar-completion.XXXXXX")
trap 'rm -rf "$scratch"' EXIT
nosock=$scratch/no-such-dir/lidar-focusd.sock
export LIDAR_FOCUSD_SOCKET=$nosock
# A directory to complete file names in.
mkdir "$scratch/files" "$scratch/files/subdir"
touch "$scratch/files/alpha.txt" "$scratch/files/beta.token"

if [[ $mode == bash-completion ]]; then
    set +eu
    # shellcheck disable=SC1090
    source "$bash_completion"
    set -eu
fi
# shellcheck disable=SC1091
source "$completion_dir/lidarctl"
# shellcheck disable=SC1091
source "$completion_dir/lidar-model"

failures=0
fail() {
    echo "FAIL [$mode]: $*"
    failures=$((failures + 1))
}

# words TEXT: TEXT's lines on one line.
words() {
    tr '\n' ' ' <<<"$1" | sed 's/ *$//'
}

# complete LINE: COMPREPLY for the cursor at the end of LINE, without repeats, in reply
# (and as keys of have). LINE is split the way readline does it for these words: at
# blanks, and '=' a word of its own.
declare -A functions=() have=()
complete_line() {
    local line=$1 func word name
    local -a split=()
    read -ra split <<<"$line"
    [[ $line == *" " || -z $line ]] && split+=("")
    COMP_WORDS=()
    for word in "${split[@]}"; do
        if [[ $word == *=* ]]; then
            COMP_WORDS+=("${word%%=*}" "=")
            [[ -n ${word#*=} ]] && COMP_WORDS+=("${word#*=}")
        else
            COMP_WORDS+=("$word")
        fi
    done
    COMP_CWORD=$((${#COMP_WORDS[@]} - 1))
    COMP_LINE=$line
    COMP_POINT=${#line}
    COMPREPLY=()
    reply=()
    have=()
    # The function bash would call: what `complete -p` registered for the command's name
    # (bash looks a path up by its last part).
    name=${COMP_WORDS[0]##*/}
    if [[ -z ${functions[$name]-} ]]; then
        func=$(complete -p -- "$name" 2>/dev/null) || true
        [[ $func =~ -F\ ([^ ]+) ]] && functions[$name]=${BASH_REMATCH[1]}
    fi
    func=${functions[$name]-}
    if [[ -z $func ]]; then
        fail "no completion registered for $name"
        return
    fi
    # As in an interactive shell: no errexit, no nounset.
    set +eu
    "$func" "${COMP_WORDS[0]}" "${COMP_WORDS[COMP_CWORD]}" "${COMP_WORDS[COMP_CWORD - 1]}"
    set -eu
    for word in "${COMPREPLY[@]}"; do
        [[ -n ${have[$word]-} ]] && continue
        have[$word]=1
        reply+=("$word")
    done
}

# expect LINE WORD...: completing LINE gives exactly the WORDs (in any order).
expect() {
    local line=$1 w ok=true
    shift
    complete_line "$line"
    local -A want=()
    for w in "$@"; do
        want[$w]=1
        [[ -n ${have[$w]-} ]] || ok=false
    done
    for w in "${reply[@]}"; do
        [[ -n ${want[$w]-} ]] || ok=false
    done
    [[ $ok == true ]] || fail "'$line': expected [$*], got [${reply[*]}]"
}

# expect_has LINE WORD...: completing LINE gives at least the WORDs.
expect_has() {
    local line=$1 w
    shift
    complete_line "$line"
    for w in "$@"; do
        [[ -n ${have[$w]-} ]] || fail "'$line': [${reply[*]}] lacks $w"
    done
}

# expect_lacks LINE WORD...: completing LINE gives none of the WORDs.
expect_lacks() {
    local line=$1 w
    shift
    complete_line "$line"
    for w in "$@"; do
        [[ -z ${have[$w]-} ]] || fail "'$line': offers $w"
    done
}

# ---------------------------------------------------------------------------- lidarctl

lidarctl_help=$("$lidarctl" --help)
# The entries of the help's two lists, "  LEFT  TEXT" (or TEXT on the lines below), as
# "SECTION<tab>LEFT": LEFT is a command with its usage, or an option with its value.
ctl_entries=$(awk '/^(Commands|Options):$/ {s = substr($0, 1, length($0) - 1); next}
    /^[^ ]/ || /^$/ {s = ""} s && /^  [^ ]/ {l = substr($0, 3); sub(/  .*/, "", l); print s "\t" l}' \
    <<<"$lidarctl_help")
# "NAME [USAGE]" of the commands, NAME the leading lower-case words.
mapfile -t ctl_commands < <(awk -F '\t' '$1 == "Commands" {split($2, f, " "); n = f[1]
    if (f[2] ~ /^[a-z][a-z0-9-]*$/) n = n " " f[2]; print n}' <<<"$ctl_entries")
# "--NAME [VALUE]" of the options: NAME and VALUE ("" for a flag).
mapfile -t ctl_options < <(awk -F '\t' '$1 == "Options" && $2 ~ /^--/ {split($2, f, " ")
    print f[1] " " f[2]}' <<<"$ctl_entries")
# The usage lines of the commands, without their descriptions.
ctl_usages=$(awk -F '\t' '$1 == "Commands" {print $2}' <<<"$ctl_entries")
if ((${#ctl_commands[@]} < 5 || ${#ctl_options[@]} < 5)); then
    fail "lidarctl --help: no commands or options found (its format changed?)"
fi

# ctl_refuses OPTION ARGS...: lidarctl refuses the command line ARGS for OPTION (an empty
# OPTION: for the command): its error is not a failed connection or a bad value but an
# unknown command or option, or OPTION not being one of the command's. An OPTION that
# lidarctl takes only with another ("--token-file: only with --tcp") is refused where the
# other one is.
ctl_refuses() {
    local option=$1 err
    shift
    err=$("$lidarctl" "$@" 2>&1 >/dev/null </dev/null) || true
    if [[ -n $option && $err =~ error:\ $option:\ only\ with\ (--[a-z0-9-]+) ]]; then
        local other=${BASH_REMATCH[1]}
        ctl_refuses "$other" "$@" "$other" "$(ctl_value "${ctl_value_names[$other]-}")"
        return
    fi
    [[ $err == *"unknown command"* || $err == *"unknown subcommand"* ]] && return 0
    [[ -n $option ]] || return 1
    [[ $err == *"error: $option: unknown option"* || $err == *"error: $option: not an option of"* ]]
}

# A dummy value for an option, by its value name: never one that reaches anything.
ctl_value() {
    case $1 in
        AXIS) echo z ;;
        MODE) echo infinity ;;
        FILE | PATH) echo "$nosock" ;;
        *) echo 1 ;;
    esac
}
declare -A ctl_value_names=()
for entry in "${ctl_options[@]}"; do
    ctl_value_names[${entry%% *}]=${entry#* }
done

# The first words, and the second words of the two-word commands.
mapfile -t ctl_first < <(printf '%s\n' "${ctl_commands[@]}" | awk '{print $1}' | sort -u)
expect "$lidarctl " "${ctl_first[@]}"
for w in "${reply[@]}"; do
    ctl_refuses "" "$w" && fail "lidarctl offers '$w', which it does not know as a command"
done
ctl_refuses "" bogus-command || fail "lidarctl takes the command 'bogus-command'"
for w in "${ctl_first[@]}"; do
    mapfile -t seconds < <(printf '%s\n' "${ctl_commands[@]}" | awk -v w="$w" '$1 == w && NF == 2 {print $2}')
    ((${#seconds[@]} > 0)) || continue
    expect "$lidarctl $w " "${seconds[@]}"
    for s in "${reply[@]}"; do
        ctl_refuses "" "$w" "$s" && fail "lidarctl offers '$w $s', which it does not know"
    done
    ctl_refuses "" "$w" bogus-subcommand || fail "lidarctl takes '$w bogus-subcommand'"
done
expect "$lidarctl st" status stage
expect "$lidarctl stage mo" move move-relative
expect "$lidarctl stage move 1 --ax" --axis
expect "$lidarctl --ax" # --axis is no global option: nothing before a command

# Each command's options: those of the help (the global ones, in no command's usage, and
# the command's own, in its usage) that lidarctl takes with the command. All of them
# together must pass; each one left out must be refused on its own.
mapfile -t ctl_global < <(printf '%s\n' "${ctl_options[@]}" | awk '{print $1}' |
    grep -vxF -f <(grep -oE -- '--[a-z0-9-]+' <<<"$ctl_usages" | sort -u) || true)
expect "$lidarctl --" "${ctl_global[@]}"
for command in "${ctl_commands[@]}"; do
    read -ra cmd_words <<<"$command"
    usage=$(awk -v c="$command" 'index($0, c) == 1 && (length($0) == length(c) ||
        substr($0, length(c) + 1, 1) == " ")' <<<"$ctl_usages")
    declare -A candidates=()
    for option in "${ctl_global[@]}" $(grep -oE -- '--[a-z0-9-]+' <<<"$usage"); do
        candidates[$option]=1
    done
    complete_line "$lidarctl $command --"
    args=("${cmd_words[@]}")
    for option in "${reply[@]}"; do
        [[ -n ${candidates[$option]-} ]] ||
            fail "'lidarctl $command --' offers $option, which the help does not give it"
        [[ $option == --help || $option == --version ]] && continue # they end the run
        args+=("$option")
        [[ -n ${ctl_value_names[$option]-} ]] && args+=("$(ctl_value "${ctl_value_names[$option]}")")
    done
    err=$("$lidarctl" "${args[@]}" 2>&1 >/dev/null </dev/null) || true
    if [[ $err =~ error:\ (--[a-z0-9-]+):\ (unknown\ option|not\ an\ option\ of|only\ with) ]]; then
        fail "'lidarctl $command --' offers ${BASH_REMATCH[1]}, which lidarctl refuses there: $err"
    fi
    for option in "${!candidates[@]}"; do
        [[ -n ${have[$option]-} ]] && continue
        one=("${cmd_words[@]}" "$option")
        [[ -n ${ctl_value_names[$option]-} ]] && one+=("$(ctl_value "${ctl_value_names[$option]}")")
        ctl_refuses "$option" "${one[@]}" ||
            fail "'lidarctl $command --' lacks $option, which lidarctl takes there"
    done
    unset candidates
done
ctl_refuses --bogus-option status --bogus-option || fail "lidarctl takes --bogus-option"
ctl_refuses --axis status --axis z || fail "lidarctl takes --axis with status"
# An option given once is not offered again (lidarctl refuses it twice).
expect_lacks "$lidarctl --json status --" --json
expect_has "$lidarctl --json status --" --no-wait

# Values.
expect "$lidarctl stage move 1 --axis " z x y tip tilt
expect "$lidarctl stage move 1 --axis t" tip tilt
modes=(infinity max-capture dynamic-range given-q)
expect "$lidarctl focus calibrate --target " "${modes[@]}"
expect "$lidarctl focus calibrate --target=dy" dynamic-range
expect "$lidarctl focus set-target " "${modes[@]}"
# lidarctl checks a target itself, before it connects.
for m in "${reply[@]}" bogus-target; do
    err=$("$lidarctl" focus set-target "$m" 2>&1) || true
    if [[ $err == *"is not one of"* ]]; then
        [[ $m == bogus-target ]] || fail "lidarctl refuses the target '$m' it offers"
    elif [[ $m == bogus-target ]]; then
        fail "lidarctl takes the target 'bogus-target'"
    fi
done
# The program's own list of target modes, from its message for a bad one.
err=$("$lidarctl" focus set-target bogus-target 2>&1) || true
program_modes=$(sed -n 's/.*is not one of //p' <<<"$err" | tr -d ' ' | tr ',' '\n' | sort)
[[ $program_modes == "$(printf '%s\n' "${modes[@]}" | sort)" ]] ||
    fail "lidarctl's target modes are [$(words "$program_modes")], not [${modes[*]}]"

# File names after every option whose value is a FILE or PATH, none after the others.
cd "$scratch/files"
for entry in "${ctl_options[@]}"; do
    option=${entry%% *}
    value=${entry#* }
    [[ -n $value ]] || continue
    case $value in
        FILE | PATH)
            expect_has "$lidarctl $option " alpha.txt beta.token subdir
            expect "$lidarctl $option al" alpha.txt
            ;;
        *) expect_lacks "$lidarctl $option " alpha.txt subdir ;;
    esac
done
for option in --socket --token-file --password-file --tls-ca; do
    expect_has "$lidarctl $option " alpha.txt
done
expect "$lidarctl --socket=be" beta.token

# The program as typed: a relative path, a name on PATH, a path that is not there.
cd "$bin_dir/.."
mapfile -t seconds < <(printf '%s\n' "${ctl_commands[@]}" | awk '$1 == "stage" && NF == 2 {print $2}')
expect "./${bin_dir##*/}/lidarctl stage " "${seconds[@]}"
PATH=$bin_dir:$PATH expect_has "lidarctl " status
expect "$scratch/no-such-dir/lidarctl "

# ------------------------------------------------------------------------- lidar-model

model_help=$("$model" --help)
# The commands: the "Command NAME:" headings, and "help" of the "Usage:" and "  or:" lines.
mapfile -t model_commands < <(awk '/^Command [a-z][a-z0-9 -]*:$/ {print substr($0, 9, length($0) - 9)}
    /^(Usage:|  or: ) lidar-model [a-z]/ {print $3}' <<<"$model_help" | sort -u)
if ((${#model_commands[@]} < 3)); then
    fail "lidar-model --help: no commands found (its format changed?)"
fi
mapfile -t model_first < <(printf '%s\n' "${model_commands[@]}" | awk '{print $1}' | sort -u)
expect "$model " "${model_first[@]}"
for command in "${model_commands[@]}"; do
    read -ra cmd_words <<<"$command"
    if [[ $command == help ]]; then
        "$model" help >/dev/null 2>&1 || fail "lidar-model refuses 'help'"
    else
        "$model" "${cmd_words[@]}" --help >/dev/null 2>&1 ||
            fail "lidar-model offers '$command', which it does not accept"
    fi
done
if "$model" bogus-command --help >/dev/null 2>&1; then
    fail "lidar-model accepts 'bogus-command'"
fi
for w in "${model_first[@]}"; do
    mapfile -t seconds < <(printf '%s\n' "${model_commands[@]}" | awk -v w="$w" '$1 == w && NF == 2 {print $2}')
    ((${#seconds[@]} > 0)) || continue
    expect "$model $w " "${seconds[@]}"
    expect "$model help $w " "${seconds[@]}"
done
mapfile -t help_first < <(printf '%s\n' "${model_first[@]}" | grep -vx help)
expect "$model help " "${help_first[@]}"
expect "$model help table1 "

# The options that stand alone: the ones lidar-model takes as its only argument.
complete_line "$model --"
offered=" ${reply[*]} "
for option in --help --version; do
    if "$model" "$option" >/dev/null 2>&1; then
        [[ $offered == *" $option "* ]] || fail "'lidar-model --' lacks $option"
    else
        [[ $offered != *" $option "* ]] || fail "'lidar-model --' offers $option, which it refuses"
    fi
done

# model_takes COMMAND ARGS...: lidar-model takes every option in ARGS for COMMAND. A bad
# option after them stops lidar-model before it runs anything, and is what the error
# names when the others are taken.
model_takes() {
    local -a cmd_words
    read -ra cmd_words <<<"$1"
    shift
    local err
    err=$("$model" "${cmd_words[@]}" "$@" --zz-no-such-option 2>&1 >/dev/null) || true
    [[ $err == "lidar-model: error: --zz-no-such-option: unknown option" ]] && return 0
    echo "    lidar-model ${cmd_words[*]} $* --zz-no-such-option: $err" >&2
    return 1
}

cd "$scratch/files"
for command in "${model_commands[@]}"; do
    [[ $command != help ]] || continue
    read -ra cmd_words <<<"$command"
    command_help=$("$model" "${cmd_words[@]}" --help)
    # "  --NAME [VALUE]" lines of the Options block; VALUE ends at two spaces.
    options_block=$(awk '/^Options:/ {s = 1; next} s && /^$/ {exit} s && /^  [^ ]/' <<<"$command_help")
    positional=false
    grep -q '^  FILE' <<<"$options_block" && positional=true
    declare -A values=()
    while IFS= read -r entry; do
        entry=${entry#  }
        entry=${entry%%  *}
        option=${entry%% *}
        value=${entry#"$option"}
        [[ $option == --* ]] && values[$option]=${value# }
    done <<<"$options_block"

    expect "$model $command --" "${!values[@]}"
    # Everything offered, together (--help would end the run: it was tried above).
    args=()
    for option in "${reply[@]}"; do
        [[ $option != --help ]] || continue
        args+=("$option")
        [[ -n ${values[$option]-} ]] && args+=(1)
    done
    model_takes "$command" "${args[@]}" ||
        fail "lidar-model $command refuses some of what '$command --' offers"
    model_takes "$command" --zz-bogus 2>/dev/null && fail "lidar-model $command takes --zz-bogus"

    if [[ $positional == true ]]; then
        expect_has "$model $command " alpha.txt subdir
    else
        expect_lacks "$model $command " alpha.txt
    fi
    for option in "${!values[@]}"; do
        value=${values[$option]}
        case $value in
            FILE | FILE...)
                expect_has "$model $command $option " alpha.txt beta.token subdir
                if [[ $value == FILE... ]]; then
                    expect_has "$model $command $option alpha.txt " beta.token
                    expect_lacks "$model $command $option alpha.txt --" "$option"
                fi
                ;;
            DIR)
                expect_has "$model $command $option " subdir
                expect_lacks "$model $command $option " alpha.txt
                ;;
            *"|"*)
                if [[ $value != *[A-Z]* ]]; then
                    # shellcheck disable=SC2086 # the values are single words
                    expect "$model $command $option " ${value//|/ }
                else
                    expect_lacks "$model $command $option " alpha.txt
                fi
                ;;
            "") [[ $positional == true ]] || expect_lacks "$model $command $option " alpha.txt ;;
            *) expect_lacks "$model $command $option " alpha.txt ;;
        esac
    done
    unset values
done

# The cases named in the requirements, spelled out.
expect "$model licel " show
expect_has "$model licel show " alpha.txt beta.token
expect "$model table1 --format " text csv json
expect "$model table1 --format=c" csv
for f in text csv json; do
    "$model" table1 --format "$f" >/dev/null 2>&1 || fail "lidar-model table1 refuses --format $f"
done
expect "$model efficiency --me" --method
expect "$model simulate --sign " +1 -1
expect "$model calibrate --profiles al" alpha.txt
expect_lacks "$model export-scc --out-dir " alpha.txt
expect_lacks "$model table1 --format text --" --format

if ((failures > 0)); then
    echo "completion.bash [$mode]: $failures failures"
    exit 1
fi
echo "completion.bash [$mode]: ok"
